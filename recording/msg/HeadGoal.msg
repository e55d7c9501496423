# A move of the head commanded by the attention server, and when it should arrive.
std_msgs/Header header          # stamp: when the move was commanded
float64 t                       # the run's clock (s) of the command
string[] targets                # the points the move is for (empty: rest pose, hold)
float64 pan                     # goal (rad)
float64 tilt                    # goal (rad)
builtin_interfaces/Time arrival # predicted arrival (the servo profile's prediction)
float64 arrival_t               # the same on the run's clock (s)
string[] tour                   # the policy's planned next fixations, when it has a plan:
                                # one entry per fixation, its point ids separated by spaces
