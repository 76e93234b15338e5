from imumocap.cli import main

raise SystemExit(main())
