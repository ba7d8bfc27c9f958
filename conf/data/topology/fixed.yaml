# Every sample on the network as given (the default): no outage, absent from the dataset's key.
name: fixed
