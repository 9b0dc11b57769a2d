scenario: exp1_in_lane
episodes: 1000000000
architectures: [ps]
