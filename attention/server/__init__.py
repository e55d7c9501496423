"""The attention server: the loop that attends to points by driving a head.

:class:`AttentionServer` (:mod:`.loop`) composes its parts, each the only owner of its
state: the points (:mod:`.store`), their positions (:mod:`.positions`) and reach
(:mod:`.reach`), the policy's view (:mod:`.view`), the waits (:mod:`.ticker`), the
readings (:mod:`.reader`), the moves (:mod:`.mover`), the dwells (:mod:`.dwell`), the
blocks behind stops the head met (:mod:`.blocker`), the fault policy applied
(:mod:`.fault_rider`), point changes from other threads (:mod:`.intake`) and the
listeners' hooks (:mod:`.listeners`). It drives any :class:`Head` (:mod:`.head`).
"""

from .head import Head, HeadReading, JointReading
from .listeners import ServerListener
from .loop import AttentionServer
from .reach import BLOCKED, STALLED

__all__ = ["AttentionServer", "BLOCKED", "Head", "HeadReading", "JointReading", "STALLED",
           "ServerListener"]
