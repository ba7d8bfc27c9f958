name: calls_ipopt
