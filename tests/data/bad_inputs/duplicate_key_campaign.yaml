name: first
name: second
scenario: exp1_in_lane
episodes: 1
architectures: [ps]
