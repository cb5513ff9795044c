"""Reading and writing the files a user edits: TOML with errors that name the line
(:mod:`~theograph.files.toml`), the checks of its entries (:mod:`~theograph.files.entries`), parameter
tables (:mod:`~theograph.files.params`), observation CSV tables with units in the column names
(:mod:`~theograph.files.csvfile`), and writers that never leave a half-written file
(:mod:`~theograph.files.writer`).  Nothing here knows what a project or an observation kind is."""
