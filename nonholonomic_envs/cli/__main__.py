from nonholonomic_envs.cli import main

raise SystemExit(main())
