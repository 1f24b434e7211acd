"""The synthesis stream: motions x bodies x cameras x detector noise, and synthetic images."""
