# Simulator ground truth for one hole. For evaluation only: the controller never reads it.

geometry_msgs/Point center       # m, base_link, centre of the hole's top opening
float64 diameter                 # m
bool in_view                     # projects inside the image and in front of the camera
float64 u                        # px, true image position (same pixel convention as FeaturePoint)
float64 v                        # px
