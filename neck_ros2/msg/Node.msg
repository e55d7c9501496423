# ros2_knowledge_graph_msgs/Node: an instance (its name is its id) of a class.
string node_name
string node_class

ros2_knowledge_graph_msgs/Property[] properties
