name: wrong_shape
