"""neck_ros2: the head as a ROS 2 participant on rmw_zenoh's wire format, without ROS.

A ROS 2 machine running rmw_zenoh (its router at ``tcp/HOST:7447``) sees the head as a
node: ``/joint_states``, ``/tf``, ``/tf_static``, the attention markers and events, and the
paper's graph (ros2_knowledge_graph's ``graph_update``) both ways. The messages are the
recording's (:mod:`recording.messages`); this package adds what rmw_zenoh needs around them.

Modules: :mod:`.wire` (key expressions, liveliness tokens, QoS strings, GIDs, attachments:
pure), :mod:`.kg_msgs` (ros2_knowledge_graph_msgs registered into rosbags' type store).

Importing this package needs nothing beyond the standard library; the parts that
serialize or open a session need the extra: ``pip install -e '.[ros2]'``.
"""
