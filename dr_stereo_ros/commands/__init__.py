"""The command-line tools: one module per console script; nothing else imports them."""
