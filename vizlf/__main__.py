from vizlf.cli import main

raise SystemExit(main())
