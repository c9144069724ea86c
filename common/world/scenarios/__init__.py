"""The built-in scenarios, one TOML file each (`mapp scenarios` lists them)."""
