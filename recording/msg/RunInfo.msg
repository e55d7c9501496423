# What a recording is of: written when the run starts and when it ends.
uint8 START=0
uint8 END=1
std_msgs/Header header
float64 t                       # the run's clock (s)
uint8 phase
string data                     # a JSON object; docs/recording.md lists its keys
