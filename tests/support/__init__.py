"""What the tests share: toy envs, a subprocess runner, small settings, the C-engine reference."""
