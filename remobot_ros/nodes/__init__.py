"""ROS 2 nodes. Each node is a module with ``main()``; its logic lives in a plain class
(``*_loop.py`` / ``*_core.py``) that the tests drive without a network."""
