"""physguide_bringup: graph runner, bag tools, launch files and the physguide command line."""
