"""``python -m studies.verification``: the verification study's command line."""

from studies.verification.study import main

raise SystemExit(main())
