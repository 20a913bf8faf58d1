"""User studies: metrics, statistics, reports and the chapter 2-4 study designs; imports trials, training and below, never services."""
