name: nan_start
