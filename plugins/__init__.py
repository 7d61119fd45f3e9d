"""Built-in dancekit plugins, registered through the `dancekit` entry-point group."""
