from prps.cli import main

raise SystemExit(main())
