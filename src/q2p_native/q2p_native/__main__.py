"""`python -m q2p_native build`: compiles every package's fixed C helpers (make setup runs it)."""

import sys

from q2p_native import main

sys.exit(main())
