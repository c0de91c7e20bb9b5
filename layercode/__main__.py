from layercode.cli import main

raise SystemExit(main())
