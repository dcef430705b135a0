import sys

from comms_broker.broker import main

sys.exit(main())
