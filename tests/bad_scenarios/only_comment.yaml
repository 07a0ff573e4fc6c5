# expect: file is empty
# nothing here
