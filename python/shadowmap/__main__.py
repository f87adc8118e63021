from shadowmap.cli import main

raise SystemExit(main())
