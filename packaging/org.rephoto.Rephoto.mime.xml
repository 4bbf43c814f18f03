<?xml version="1.0" encoding="UTF-8"?>
<!-- the session file type, so that a file manager opens *.rephoto.json with Rephoto -->
<mime-info xmlns="http://www.freedesktop.org/standards/shared-mime-info">
  <mime-type type="application/x-rephoto-session+json">
    <comment>Rephoto session</comment>
    <sub-class-of type="application/json"/>
    <glob pattern="*.rephoto.json" weight="60"/>
  </mime-type>
</mime-info>
