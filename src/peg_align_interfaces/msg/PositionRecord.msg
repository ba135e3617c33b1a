# One row of the paper's Table I: one robot position of the alignment loop.

uint32 position            # 1-based position number
float64 x                  # m, peg-tip X in base_link at this position
float64 y                  # m, peg-tip Y in base_link
float64 size_px2           # px^2, image-ellipse size (paper eq. 3)
float64 area_px2           # px^2, enclosed area of the image-ellipse
float64 rms_px             # px, fit residual
float64 center_u           # px, ellipse centre
float64 center_v           # px
float64 feature_u          # px, feature position p where the Jacobian was measured
float64 feature_v          # px
float64[4] jacobian        # px/m, row-major [du/dX du/dY; dv/dX dv/dY] used at this position (probed, or kept)
float64 step_x             # m, commanded step after this position (0 when aligned here)
float64 step_y             # m
uint32 sweep_id            # the fitter's sweep id of this position's image-ellipse
float64 swept_angle        # rad, joint-6 turn covered by this position's sweep
