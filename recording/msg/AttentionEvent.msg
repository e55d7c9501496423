# One event of the attention server.
uint8 POINTS_ADDED=0            # ids joined the server
uint8 POINTS_REMOVED=1          # ids left it
uint8 ATTEND=2                  # ids were credited; detail: how ("dwell", "sweep", "now")
uint8 UNREACHABLE=3             # ids[0] cannot be aimed at; detail: why
uint8 FIXATION=4                # a fixation was chosen for ids; values: pan, tilt (rad)
uint8 WATCHDOG=5                # the head did not reach its goal; values: pan, tilt (rad)
uint8 FAULT=6                   # detail: the fault's kind; info: its details (JSON object)
uint8 REACHABLE=7               # ids[0], reported unreachable, is in reach again
uint8 DWELL=8                   # the head arrived for ids and dwells on them
uint8 DWELL_END=9               # the dwell ended; detail: "credited" or "not credited"
uint8 IGNORED=10                # want_see target ids[0] gives no point; detail: why; info: {"type"}
uint8 SERVED=11                 # want_see target ids[0] gives points (first, or after IGNORED)
std_msgs/Header header
float64 t                       # the run's clock (s); the stamp is t in ns
uint8 kind
string[] ids
string detail
float64[] values
string info
