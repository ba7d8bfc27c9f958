name: exits
