# ros2_knowledge_graph_msgs/Property: a named value of a node.
string key
ros2_knowledge_graph_msgs/Content value
