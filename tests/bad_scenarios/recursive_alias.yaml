# expect: recursive alias
name: &a [1, *a]
