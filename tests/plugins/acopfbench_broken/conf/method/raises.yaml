name: raises
