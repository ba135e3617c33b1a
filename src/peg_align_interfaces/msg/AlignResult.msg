# The result of one /align goal, as the action returns it (Align.action's result section, field
# for field), published latched on /align/result so that `ros2 topic echo` and bag recorders see
# it: rosidl's Python package does not export the action's own Align_Result type.
# `outcome` is one of Align.Result's OUTCOME_* constants (peg_align_interfaces/action/Align).

bool success                           # true only for OUTCOME_ALIGNED
uint8 outcome                          # one of Align.Result.OUTCOME_*
string message                         # human-readable detail of the outcome
float64 final_x                        # m, peg-tip X in base_link when aligned (or when stopped)
float64 final_y                        # m
float64 final_size_px2                 # px^2
peg_align_interfaces/PositionRecord[] positions   # the paper's Table I
uint32 probe_moves                     # number of probe moves made
float64 swept_angle                    # rad, total joint-6 turn over all sweeps
float64 duration                       # s of the robot's clock, goal accepted to result
