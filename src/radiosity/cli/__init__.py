"""The command line: ``radiosity COMMAND`` (:mod:`.app`), a thin layer over the library."""
