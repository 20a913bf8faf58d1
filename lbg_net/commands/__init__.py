"""The lbg-net sub-commands, one module each; each imports its implementation when it runs, so 'lbg-net --help' starts fast (the top layer: may import everything)."""
