name: hangs
