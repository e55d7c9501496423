# The attention points at one state read of the attention server, in the robot frame.
# Published once per sample, with the same stamp as that read's /joint_states.
std_msgs/Header header          # frame_id: the robot frame the positions are given in
float64 t                       # the run's clock (s) of the read; the stamp is t in ns
string[] ids                    # point ids (type.instance.k), in the server's order
float64[] positions             # x, y, z of each id in turn (m): 3 values per id
float64[] unattended            # s since the point last left the fovea (0 while in it)
bool[] in_fovea                 # whether the point projects inside the fovea now
string[] targets                # the current fixation's targets
