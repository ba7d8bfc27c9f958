name: interrupts
