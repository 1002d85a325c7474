"""Run directories: their files and names (`directory`), checkpoints (`checkpoint`, the only
module that imports orbax), what resuming needs (`resume`) and stop requests (`signals`)."""
