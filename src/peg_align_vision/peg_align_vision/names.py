"""Names of the vision nodes' ROS interface: the one place other packages import them from."""

FEATURE_TOPIC = '/tracker/feature'
SELECT_SERVICE = '/tracker/select'
DETECT_SERVICE = '/tracker/detect'
ELLIPSE_TOPIC = '/ellipse_fitter/ellipse'
SWEEP_SERVICE = '/ellipse_fitter/sweep'
