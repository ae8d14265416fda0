import sys

try:
    from stewart_pin.cli import main
except KeyboardInterrupt:  # Ctrl-C while the package itself is being imported
    print("stewart-pin: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
