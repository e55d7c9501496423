# ros2_knowledge_graph_msgs/Graph: the whole graph.
ros2_knowledge_graph_msgs/Node[] nodes
ros2_knowledge_graph_msgs/Edge[] edges
