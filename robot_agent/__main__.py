import sys

from robot_agent.agent import main

sys.exit(main())
