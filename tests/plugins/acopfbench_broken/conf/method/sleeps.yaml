name: sleeps
