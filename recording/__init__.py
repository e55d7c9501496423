"""recording: the run as ROS 2 messages - rosbag2 MCAP files, their replay, and the live view.
"""
