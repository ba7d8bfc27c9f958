name: too_few
