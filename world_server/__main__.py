import sys

from world_server.server import main

sys.exit(main())
