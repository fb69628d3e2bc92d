# Makes srl/conf (a link to conf/) a package, so Hydra finds the configs of installed console scripts.
