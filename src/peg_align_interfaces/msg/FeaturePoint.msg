# One tracked point feature (a small hole) in one camera frame, or a detection candidate.
# Image coordinates throughout this package: u = column, v = row, in pixels, (0, 0) at the
# centre of the top-left pixel (the OpenCV convention), sub-pixel values allowed.

uint8 STATE_IDLE = 0       # no feature selected yet
uint8 STATE_TRACKING = 1   # u, v valid for this frame
uint8 STATE_LOST = 2       # track lost; reason in `message`; select again to resume
uint8 STATE_CANDIDATE = 3  # a detection candidate (DetectFeatures), not a track
uint8 STATE_OCCLUDED = 4   # hidden for now (behind the peg's image, or not measurable); u, v = where the
                           # motion model predicts it; the track resumes by itself when it reappears
uint8 STATE_STALE = 5      # the camera's frames froze (the same image while the robot moved): u, v are the
                           # last measured; the track resumes when the images change again

std_msgs/Header header     # stamp = capture stamp of the image it was measured in; frame_id = camera optical frame
float64 u                  # px, column of the feature centre
float64 v                  # px, row of the feature centre
float64 quality            # 0..1, edge contrast and shape score (1 = crisp round dark blob)
float64 radius_px          # px, apparent radius of the feature
uint8 state                # one of STATE_*
string message             # why the track was lost or is occluded, empty otherwise
float64 mask_clearance_px  # px from (u, v) to the nearest pixel of the peg's self-mask (inf: no mask learned)
