-- The seed's Intersect.png / NoIntersect.png pair: the same long hair grown without
-- and with ellipsoid collision. Without it the strands fall through the skull and show
-- through the face and neck; with it they drape over the head.
--   grsh examples/gallery/collision.lua    (writes intersect.png and no-intersect.png)
local style = require('lib.long_hair')
style.render(style.scene({collision = false}), 'intersect.png')
style.render(style.scene({collision = true}), 'no-intersect.png')
