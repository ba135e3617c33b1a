# The image-ellipse traced by the tracked feature while joint 6 turns (one sweep), fitted by
# linear least squares (Yoshimi and Allen 1995):
#   u(theta) = a cos(theta) + b sin(theta) + c
#   v(theta) = d cos(theta) + e sin(theta) + f
# theta = joint-6 angle (rad) at the image's stamp; u, v in px (see FeaturePoint).

std_msgs/Header header     # stamp = stamp of the last sample used; frame_id = camera optical frame
uint32 sweep_id            # id returned by SweepControl START
bool final                 # true: end-of-sweep fit; false: a running fit published during the sweep
bool valid                 # false: no fit; `message` says why (e.g. too few samples)
string message             # why there is no fit, empty when valid

float64 a                  # px
float64 b                  # px
float64 c                  # px, centre u
float64 d                  # px
float64 e                  # px
float64 f                  # px, centre v
float64 center_u           # px (= c)
float64 center_v           # px (= f)
float64 size_px2           # px^2, paper eq. 3: (a^2 + b^2 + d^2 + e^2) * pi / 2; zero only for a point: the stop signal
float64 area_px2           # px^2, enclosed area pi * |a e - b d| (NOT the paper's "area")
float64 rms_px             # px, rms residual of the fit
float64 center_sigma_px    # px, 1-sigma uncertainty of the centre (from the residual)
float64 size_sigma_px2     # px^2, 1-sigma uncertainty of size_px2
float64 size_noise_px2     # px^2, the size_px2 that noise alone gives a perfectly aligned feature
                           # (the noise-aware stop rule's floor)
uint32 n_samples           # samples used
uint32 n_dropped           # features dropped (no joint state at their stamp, lost, NaN)
float64 theta_start        # rad, unwrapped joint-6 angle of the first sample
float64 theta_span         # rad, signed theta range covered (last - first)

# The samples themselves (for figures and offline checks); same length as n_samples.
float64[] sample_theta     # rad
float64[] sample_u         # px
float64[] sample_v         # px
