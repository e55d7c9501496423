# ros2_knowledge_graph_msgs/Edge: a directed edge holding one Content.
string source_node_id
string target_node_id

ros2_knowledge_graph_msgs/Content content
